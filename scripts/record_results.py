#!/usr/bin/env python3
"""Run the main job and keep its JSON summary, with its provenance, for the site's results.

Usage: python scripts/record_results.py [--name NAME] [run_stack options]
       python scripts/record_results.py --study

Runs ``python scripts/run_stack.py --json ...`` into a scratch folder and writes
``docs/results/data/NAME.json`` (default ``main_job``): the summary (without the scratch paths
of its bags and figures) and where it comes from (the command, the commit, the date, the
machine and its load). The site's result pages render their tables from these files:
``main_job`` (the main job, fidelity) and ``experiment``, the stand-in of Section V-B:

    python scripts/record_results.py
    python scripts/record_results.py --name experiment \
        --scenario src/qg_common/scenarios/experiment.yaml --friction-table model

``--study``: the learning study instead (``scripts/learning_study.py``, in process), its
numbers to ``docs/results/data/learning.json`` and its figure to ``docs/learning_experiment.png``.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

DATA = os.path.join(qg_env.REPO, 'docs', 'results', 'data')


def _git(*args):
    import subprocess
    return subprocess.check_output(['git', '-C', qg_env.REPO] + list(args), text=True).strip()


def machine():
    """The machine in one line: cores, CPU model, load average."""
    model = ''
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            model = next((line.split(':', 1)[1].strip() for line in cpuinfo
                          if line.startswith('model name')), '')
    except OSError:
        pass
    load = ' '.join('%.2f' % v for v in os.getloadavg())
    return '%d cores (%s), %s, load average %s' % (os.cpu_count(), model or 'unknown CPU',
                                                   os.uname().machine, load)


if __name__ == '__main__':
    qg_env.ensure()

    import datetime
    import json
    import subprocess
    import tempfile

    options = sys.argv[1:]
    name = 'main_job'
    study = options[:1] == ['--study']
    if study:
        name, options = 'learning', options[1:]
    if options[:1] == ['--name'] and len(options) > 1:
        name, options = options[1], options[2:]
    out = os.path.join(DATA, name + '.json')
    with tempfile.TemporaryDirectory() as scratch:
        summary_path = os.path.join(scratch, 'summary.json')
        if study:
            figure = os.path.join('docs', 'learning_experiment.png')
            command = ['python', 'scripts/learning_study.py', '--json', 'S.json', '--figure',
                       figure] + options
            argv = [os.path.join(qg_env.REPO, 'scripts', 'learning_study.py'), '--json',
                    summary_path, '--figure', os.path.join(qg_env.REPO, figure)] + options
        else:
            command = ['python', 'scripts/run_stack.py', '--json', 'S.json'] + options
            argv = [os.path.join(qg_env.REPO, 'scripts', 'run_stack.py'), '--json', summary_path,
                    '--out', os.path.join(scratch, 'run')] + options
        before = machine()
        code = subprocess.call([sys.executable] + argv, cwd=qg_env.REPO)
        if code != 0:
            sys.stderr.write('error: %s exited with code %d; nothing written\n'
                             % (command[1], code))
            sys.exit(code)
        with open(summary_path) as handle:
            summary = json.load(handle)
    for key in ('bags', 'figures'):
        summary.pop(key, None)
    dirty = _git('status', '--porcelain', '--', 'src')
    record = {
        'provenance': {
            'command': ' '.join(command),
            # the code measured: the last commit that changed src/ (or its uncommitted change)
            'commit': _git('log', '-1', '--format=%h', '--', 'src') + (' (src modified)' if dirty else ''),
            'regenerate': ' '.join(['python', 'scripts/record_results.py'] + sys.argv[1:]),
            'date': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC'),
            'machine': before,
            'machine_at_end': machine(),
        },
        'summary': summary,
    }
    os.makedirs(DATA, exist_ok=True)
    with open(out, 'w') as handle:
        json.dump(record, handle, indent=2)
        handle.write('\n')
    print('written: %s' % os.path.relpath(out, qg_env.REPO))
