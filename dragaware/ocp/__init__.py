"""The ground truth: the paper's quadrotor OCP and its relaxed layered form, solved by IPOPT.

* :mod:`.grid`: the keyframe-aligned time grid;
* :mod:`.objective`: the paper's objective on a grid trajectory (shared by every method compared);
* :mod:`.transcription`: multiple shooting of the vehicle model on the grid (variables, defects, bounds);
* :mod:`.guess`: initial guesses (the SE(3) closed loop flying min-snap, or a plain one);
* :mod:`.full` and :mod:`.relaxed`: the two problems, declared on a transcription and solved;
* :mod:`.solution`: the result and its OCP.json form.
"""
