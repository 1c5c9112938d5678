"""Control-profile design (`wetclutch optimize`): profiles, objectives, the optimiser, results."""
