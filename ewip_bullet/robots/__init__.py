"""The robots of the toolkit, one package each (issue 30): its parameters, URDF generator and simulation.

* :mod:`ewip_bullet.robots.ewip2`: the two-wheeled extendable robot in 3D (two planar E-WIPs side by side).

The planar E-WIP's modules are still ``ewip_bullet.params``, ``ewip_bullet.urdf`` and ``ewip_bullet.sim``.
"""
