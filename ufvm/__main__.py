from ufvm.cli import main

raise SystemExit(main())
