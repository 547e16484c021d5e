"""Thinking node: Evaluate, IdentifyNeed, PlanEvidence, Verify, UpdateObject; owns O_t."""
