"""The live operator console (``bipedbc console``): a real person balances the robot through the Balance Feedback
Interface in the browser; the episodes are recorded as demonstrations (docs/console.md)."""
