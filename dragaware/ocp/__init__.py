"""The ground truth: the paper's quadrotor OCP and its relaxed layered form, solved by IPOPT.

* :mod:`.grid`: the keyframe-aligned time grid;
* :mod:`.objective`: the paper's objective on a grid trajectory (shared by every method compared);
* :mod:`.transcription`: multiple shooting of the vehicle model on the grid (variables, defects, bounds);
* :mod:`.guess`: initial guesses (the SE(3) closed loop flying min-snap, or a plain one);
* :mod:`.layered`: one trajectory cost and one feasible set for the full OCP and its relaxations
  (reference free on the grid or a spline; quadratic or l1 gap), declared and solved;
* :mod:`.full` and :mod:`.relaxed`: the two problems' entry points;
* :mod:`.solution`: the result and its OCP.json form.
"""
