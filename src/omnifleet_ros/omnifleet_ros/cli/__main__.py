import sys

from omnifleet_ros.cli import main

sys.exit(main())
