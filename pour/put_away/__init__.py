"""The put-away task: pick a tool by its `grasp` region and put it into a container (`run_put_away_episode`)."""
