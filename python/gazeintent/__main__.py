"""``python -m gazeintent``: the ``gazeintent`` command line (:mod:`gazeintent.apps.cli`)."""

import sys

from gazeintent.apps.cli import main

sys.exit(main())
