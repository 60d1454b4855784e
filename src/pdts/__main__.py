import sys

from pdts.cli import main

if __name__ == "__main__":  # spawned grid workers import this module too; they must not run it
    sys.exit(main())
