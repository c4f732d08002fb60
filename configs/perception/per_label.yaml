# Each changed label its own event, shown to the novelty detector one after another (paper §5.1;
# docs/agent.md): the step's reward combines the events' rewards.
_target_: curiotorch.perception.PerLabelEvent
_partial_: true
name: per_label
combine: mean                 # the step's reward: mean | max | sum of the events' rewards
