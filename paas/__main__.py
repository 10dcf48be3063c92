"""`python -m paas ...` is `paas ...`."""

import sys

from paas.cli import main

sys.exit(main())
