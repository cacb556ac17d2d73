from pathlib import Path

from setuptools import find_packages, setup

package_name = 'qg_tuner'


def sibling(name):
    """A qg package of the same source tree, by a direct reference: pip installs it from here
    and never looks for a package of that name on PyPI. colcon (ament_python) reads setup.py
    too, hence setup()'s metadata rather than PEP 621's."""
    return f'{name} @ {(Path(__file__).resolve().parent.parent / name).as_uri()}'


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    python_requires='>=3.10',
    install_requires=[sibling('qg_common'), sibling('qg_controller'), sibling('qg_recording'),
                      'numpy>=1.22', 'scipy>=1.8', 'control>=0.10', 'matplotlib>=3.6',
                      'PyYAML>=6.0', 'threadpoolctl>=3.1'],
    zip_safe=False,
    maintainer='qg developers',
    maintainer_email='qg@example.com',
    description='Offline tuner of the injected step, friction identification and time offset.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'tune = qg_tuner.cli:main',
            'identify = qg_tuner.identify_cli:main',
            'learn = qg_tuner.learn_cli:main',
        ],
    },
)
