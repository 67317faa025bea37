"""The signals of a trial that are not the loop's: reference and disturbances."""
