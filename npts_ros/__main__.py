"""``python -m npts_ros <tool>``: see :mod:`npts_ros.cli`."""

import sys

from npts_ros.cli import main

sys.exit(main())
