"""Data the project makes itself: expert demos from the simulator recorded to LeRobotDatasets
(:mod:`.record`, with how their clouds were made in :mod:`.recording_settings`), a synthetic
point-cloud task that needs no simulator (:mod:`.synthetic`, for the fast tests), and the
opt-in faster chunk queries of LeRobot's dataset (:mod:`.column_queries`)."""
