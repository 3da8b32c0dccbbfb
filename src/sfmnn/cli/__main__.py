"""python -m sfmnn.cli"""

import sys

from sfmnn.cli import main

sys.exit(main())
