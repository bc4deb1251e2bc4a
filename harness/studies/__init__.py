"""The paper's studies, one module each (``python -m harness <study>``):
:mod:`.tune` (mount tuning for engine-tone damping), :mod:`.gust` (gust
oscillograms), :mod:`.afc` (frequency response), :mod:`.taxi` (bending PSD
on the runway), :mod:`.turbulence` (continuous turbulence), :mod:`.fatigue`
(panel fatigue resource), :mod:`.report` (all of them, the main job), and
the in-vacuo :mod:`.modes` and aeroelastic :mod:`.flutter` tables."""
