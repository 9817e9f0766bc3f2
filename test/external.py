"""
Where the tests find bags recorded by other people's tools (optional data).

``NPTS_EXTERNAL_BAGS`` names the folder; by default it is ``shared/external-bags`` beside
the checkout, where CI lays it. Tests that need a bag skip, with the reason, when it is
absent.
"""

import os
from pathlib import Path

EXTERNAL = Path(os.environ.get(
    'NPTS_EXTERNAL_BAGS',
    Path(__file__).resolve().parents[2] / 'shared' / 'external-bags'))
