"""The task as a state machine of skills, the executor loop and recovery hooks."""
