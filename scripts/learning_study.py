#!/usr/bin/env python3
"""Why one step cannot cancel the lobe of the experiment stand-in, and what learning does.

    python scripts/learning_study.py [--figure PNG] [--json PATH]

The code is ``qg_stack.learning_study``; the site's results page shows its figure and numbers.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

    from qg_stack.learning_study import main

    sys.exit(main())
