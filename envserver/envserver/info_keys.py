"""Info keys that mean something to the service, whatever the env.

An env reports them in the ``info`` that ``step`` returns, and the service turns them into
fields of its reply. Any gymnasium env may use them; the valve env does.
"""

# The action the env executed in place of the one it was sent (float32, the action's
# shape). The service sends it as StepResult.executed_actions, so that a learner's replay
# holds what was played.
EXECUTED_ACTION = "executed_action"
