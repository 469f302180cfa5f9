"""Generated from proto/ by python -m envserver.protogen."""
