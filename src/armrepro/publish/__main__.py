"""``python -m armrepro.publish``: see :mod:`armrepro.publish.publish`."""

import sys

from armrepro.publish.publish import main

sys.exit(main())
