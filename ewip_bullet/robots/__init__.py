"""The robots, one package each: what is a robot's own (its parameters, URDF generator, simulations in
each engine, symbolic model and its code, and the model-against-engine agreement check).

* :mod:`ewip_bullet.robots.ewip`: the planar E-WIP of the paper (one wheel, an extendable link, a bob);
* :mod:`ewip_bullet.robots.ewip2`: the two-wheeled extendable robot in 3D (two planar E-WIPs side by side).

What every robot shares lives outside: the task core and backends' interface (:mod:`ewip_bullet.envs`), the
disturbances, the episode runner, the metrics, the media, training, experiments and statistics.
"""
