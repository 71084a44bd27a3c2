"""Studies of the paper: the single collision (§V-B), the claims, and `bimanual reproduce`."""
