"""skillswitch."""
