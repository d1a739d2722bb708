from scanimate.cli import main

raise SystemExit(main())
