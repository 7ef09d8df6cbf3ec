"""
Sweeps and sim-to-real identification of the twin on a Dask cluster (no ROS).

``grid`` parses the swept keys (``NODE.PARAM`` or ``sim.<twin key>``) into points,
``cluster`` opens a Dask client (a loopback-only local cluster or an existing scheduler) and
runs tasks with progress and cancellation, ``runner`` is one closed-loop run per point and
seed (:func:`trampoline_quadruped.sim.closed_loop.run_summary`), ``plots`` draws the table,
``identify`` fits twin keys to a bag with CMA-ES. docs/SCALING.md explains the clusters.
"""
