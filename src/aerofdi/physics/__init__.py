"""The physics model: a user's linear engine model, loaded, discretised and simulated."""
