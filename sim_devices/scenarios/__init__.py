"""Named, seeded starting states, the faults a scenario schedules, and scripted arm motions."""
