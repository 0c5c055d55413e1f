"""What the tools write and read back safely: strict CSV tables (:mod:`.csvtable`), the manifest of the files
a tool wrote (:mod:`.manifest`, so ``--force`` removes only those) and OS folder locks (:mod:`.folder_lock`)."""
