"""``python -m tcwm_gym.cli`` (used under ``torchrun -m``)."""

import sys

from tcwm_gym.cli import main

sys.exit(main())
