"""The largest sizes the package accepts, checked before any work starts.

A size in a config or on a command line is work or memory: ``n_envs: 1e8`` would compile for minutes and a
layer of 2e9 units allocate 176 GB before anything else is checked. Each bound below is far above what the
project uses (in brackets) and far below what would stall a machine; a value past it is a one-line error
naming the key and the bound (through :func:`ewip_bullet.schema.number`). YAML's own bounds (its size and
its aliases) are :data:`ewip_bullet.schema.MAX_YAML_BYTES` and :data:`~ewip_bullet.schema.MAX_YAML_NODES`.
"""

#: Robots of one env or one training run: ``n_envs``, ``num_envs`` [configs: up to 128].
MAX_ROBOTS = 65_536
#: Robots and references drawn once for a JAX env's randomization: ``bank_size`` [default 1024].
MAX_BANK = 100_000
#: Bootstrap replications of a statistic: ``--reps`` [default 2000].
MAX_BOOTSTRAP_REPS = 100_000
#: A video's width or height in pixels: ``video.width``, ``video.height`` [640 x 480].
MAX_VIDEO_SIDE = 4096
#: Units in one layer of a network: ``net_arch``, a policy folder's ``actor.layers`` [up to 400].
MAX_LAYER_UNITS = 8192
