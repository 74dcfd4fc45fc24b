import sys

from jellywarp.cli import main

sys.exit(main())
