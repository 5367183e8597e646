"""Pure, batched geometry functions shared by the policy, the processor and the simulator."""
