import sys

from ufvm.study import main

sys.exit(main())
