"""Layer 1, the method: what decides which object a person looks at, with no I/O.

The numeric kernels are Rust (:mod:`gazeintent._core`); this layer holds the data types
(:mod:`~gazeintent.method.types`), the world-camera model (:mod:`~gazeintent.method.camera`), the
gaze window, the saliency hypotheses, the paper's classifier (:mod:`~gazeintent.method.intent`),
the baselines, the decision model (:mod:`~gazeintent.method.decision`), the tracker that keeps one
id per object (:mod:`~gazeintent.method.tracking`), the eye-gesture confirmer
(:mod:`~gazeintent.method.gesture`) and the per-sample :mod:`~gazeintent.method.pipeline` that
chains them. It imports nothing from :mod:`gazeintent.adapters` or :mod:`gazeintent.apps`.
"""
