"""Learning environments: dm_env on dm_control, and a Gymnasium adapter."""
