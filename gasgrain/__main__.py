import sys

from gasgrain.cli.main import main


sys.exit(main())
