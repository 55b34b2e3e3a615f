import sys

from lumiscape.cli import main

sys.exit(main())
