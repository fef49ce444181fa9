"""Framework-free policies: numpy networks, MCP composition, saved-policy format."""
