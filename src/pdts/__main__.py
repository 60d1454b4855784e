import sys

from pdts.cli import main

sys.exit(main())
