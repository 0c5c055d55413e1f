"""Pictures of runs: frames (:mod:`.render`), MP4 videos (:mod:`.video`) and plot styling (:mod:`.plotting`)."""
