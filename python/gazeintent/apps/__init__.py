"""Layer 3, the applications: the ``gazeintent`` command line (:mod:`~gazeintent.apps.cli`, one
module per subcommand), the live loop (:mod:`~gazeintent.apps.live`), the demo, the evaluation on
the simulator and on real recordings, the simulator itself (:mod:`~gazeintent.apps.simulate`,
:mod:`~gazeintent.apps.scene`) and the stand-in robot.

Applications may use both lower layers; nothing below imports from here.
"""
