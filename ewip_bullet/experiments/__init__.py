"""Many training runs on Ray: grids over variants and seeds (:mod:`.study`, ``ewip study``) and hyperparameter
searches (:mod:`.tune`, ``ewip tune``). Each imports Ray only when it runs."""
