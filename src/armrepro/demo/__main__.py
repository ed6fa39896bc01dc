"""``python -m armrepro.demo``: see :mod:`armrepro.demo.demo`."""

from armrepro.demo.demo import main

main()
