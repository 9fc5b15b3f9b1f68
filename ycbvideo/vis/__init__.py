"""Pictures for people: annotation overlays (``overlay``: each object's model rendered at its pose and drawn
over the frame, in its class's colour, with its name), used by the annotation report, the pose tool,
``ycbv render`` and the demo. Above ``render`` and ``formats``, which it draws from."""
