"""Generated from proto/ by scripts/protogen.py."""
