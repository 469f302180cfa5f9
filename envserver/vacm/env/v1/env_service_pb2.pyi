from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class DType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DTYPE_UNSPECIFIED: _ClassVar[DType]
    DTYPE_UINT8: _ClassVar[DType]
    DTYPE_FLOAT32: _ClassVar[DType]
    DTYPE_FLOAT64: _ClassVar[DType]
    DTYPE_INT32: _ClassVar[DType]
    DTYPE_INT64: _ClassVar[DType]
    DTYPE_BOOL: _ClassVar[DType]
DTYPE_UNSPECIFIED: DType
DTYPE_UINT8: DType
DTYPE_FLOAT32: DType
DTYPE_FLOAT64: DType
DTYPE_INT32: DType
DTYPE_INT64: DType
DTYPE_BOOL: DType

class Tensor(_message.Message):
    __slots__ = ("dtype", "shape", "data")
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    dtype: DType
    shape: _containers.RepeatedScalarFieldContainer[int]
    data: bytes
    def __init__(self, dtype: _Optional[_Union[DType, str]] = ..., shape: _Optional[_Iterable[int]] = ..., data: _Optional[bytes] = ...) -> None: ...

class NamedTensor(_message.Message):
    __slots__ = ("name", "tensor")
    NAME_FIELD_NUMBER: _ClassVar[int]
    TENSOR_FIELD_NUMBER: _ClassVar[int]
    name: str
    tensor: Tensor
    def __init__(self, name: _Optional[str] = ..., tensor: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class BoxSpace(_message.Message):
    __slots__ = ("shape", "dtype", "low", "high")
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    LOW_FIELD_NUMBER: _ClassVar[int]
    HIGH_FIELD_NUMBER: _ClassVar[int]
    shape: _containers.RepeatedScalarFieldContainer[int]
    dtype: DType
    low: Tensor
    high: Tensor
    def __init__(self, shape: _Optional[_Iterable[int]] = ..., dtype: _Optional[_Union[DType, str]] = ..., low: _Optional[_Union[Tensor, _Mapping]] = ..., high: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class NamedBoxSpace(_message.Message):
    __slots__ = ("name", "space")
    NAME_FIELD_NUMBER: _ClassVar[int]
    SPACE_FIELD_NUMBER: _ClassVar[int]
    name: str
    space: BoxSpace
    def __init__(self, name: _Optional[str] = ..., space: _Optional[_Union[BoxSpace, _Mapping]] = ...) -> None: ...

class GetSpecRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Spec(_message.Message):
    __slots__ = ("env_id", "num_envs", "observation", "action", "max_episode_steps", "scenarios", "default_scenario", "server_version", "env_kwargs_json", "info_keys", "critic_info_keys", "training_reset_options_json")
    ENV_ID_FIELD_NUMBER: _ClassVar[int]
    NUM_ENVS_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    MAX_EPISODE_STEPS_FIELD_NUMBER: _ClassVar[int]
    SCENARIOS_FIELD_NUMBER: _ClassVar[int]
    DEFAULT_SCENARIO_FIELD_NUMBER: _ClassVar[int]
    SERVER_VERSION_FIELD_NUMBER: _ClassVar[int]
    ENV_KWARGS_JSON_FIELD_NUMBER: _ClassVar[int]
    INFO_KEYS_FIELD_NUMBER: _ClassVar[int]
    CRITIC_INFO_KEYS_FIELD_NUMBER: _ClassVar[int]
    TRAINING_RESET_OPTIONS_JSON_FIELD_NUMBER: _ClassVar[int]
    env_id: str
    num_envs: int
    observation: _containers.RepeatedCompositeFieldContainer[NamedBoxSpace]
    action: BoxSpace
    max_episode_steps: int
    scenarios: _containers.RepeatedScalarFieldContainer[str]
    default_scenario: str
    server_version: str
    env_kwargs_json: str
    info_keys: _containers.RepeatedScalarFieldContainer[str]
    critic_info_keys: _containers.RepeatedScalarFieldContainer[str]
    training_reset_options_json: str
    def __init__(self, env_id: _Optional[str] = ..., num_envs: _Optional[int] = ..., observation: _Optional[_Iterable[_Union[NamedBoxSpace, _Mapping]]] = ..., action: _Optional[_Union[BoxSpace, _Mapping]] = ..., max_episode_steps: _Optional[int] = ..., scenarios: _Optional[_Iterable[str]] = ..., default_scenario: _Optional[str] = ..., server_version: _Optional[str] = ..., env_kwargs_json: _Optional[str] = ..., info_keys: _Optional[_Iterable[str]] = ..., critic_info_keys: _Optional[_Iterable[str]] = ..., training_reset_options_json: _Optional[str] = ...) -> None: ...

class SessionRequest(_message.Message):
    __slots__ = ("id", "reset", "step")
    ID_FIELD_NUMBER: _ClassVar[int]
    RESET_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    id: int
    reset: ResetRequest
    step: StepRequest
    def __init__(self, id: _Optional[int] = ..., reset: _Optional[_Union[ResetRequest, _Mapping]] = ..., step: _Optional[_Union[StepRequest, _Mapping]] = ...) -> None: ...

class ResetRequest(_message.Message):
    __slots__ = ("envs",)
    ENVS_FIELD_NUMBER: _ClassVar[int]
    envs: _containers.RepeatedCompositeFieldContainer[EnvReset]
    def __init__(self, envs: _Optional[_Iterable[_Union[EnvReset, _Mapping]]] = ...) -> None: ...

class EnvReset(_message.Message):
    __slots__ = ("seed", "scenario", "options_json")
    SEED_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_JSON_FIELD_NUMBER: _ClassVar[int]
    seed: int
    scenario: str
    options_json: str
    def __init__(self, seed: _Optional[int] = ..., scenario: _Optional[str] = ..., options_json: _Optional[str] = ...) -> None: ...

class StepRequest(_message.Message):
    __slots__ = ("actions",)
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    actions: Tensor
    def __init__(self, actions: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class SessionResponse(_message.Message):
    __slots__ = ("id", "result")
    ID_FIELD_NUMBER: _ClassVar[int]
    RESULT_FIELD_NUMBER: _ClassVar[int]
    id: int
    result: StepResult
    def __init__(self, id: _Optional[int] = ..., result: _Optional[_Union[StepResult, _Mapping]] = ...) -> None: ...

class StepResult(_message.Message):
    __slots__ = ("observation", "reward", "terminated", "truncated", "final_observations", "info", "failures", "executed_actions")
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    FINAL_OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    INFO_FIELD_NUMBER: _ClassVar[int]
    FAILURES_FIELD_NUMBER: _ClassVar[int]
    EXECUTED_ACTIONS_FIELD_NUMBER: _ClassVar[int]
    observation: _containers.RepeatedCompositeFieldContainer[NamedTensor]
    reward: Tensor
    terminated: Tensor
    truncated: Tensor
    final_observations: _containers.RepeatedCompositeFieldContainer[FinalObservation]
    info: _containers.RepeatedCompositeFieldContainer[NamedTensor]
    failures: _containers.RepeatedCompositeFieldContainer[EnvFailure]
    executed_actions: Tensor
    def __init__(self, observation: _Optional[_Iterable[_Union[NamedTensor, _Mapping]]] = ..., reward: _Optional[_Union[Tensor, _Mapping]] = ..., terminated: _Optional[_Union[Tensor, _Mapping]] = ..., truncated: _Optional[_Union[Tensor, _Mapping]] = ..., final_observations: _Optional[_Iterable[_Union[FinalObservation, _Mapping]]] = ..., info: _Optional[_Iterable[_Union[NamedTensor, _Mapping]]] = ..., failures: _Optional[_Iterable[_Union[EnvFailure, _Mapping]]] = ..., executed_actions: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class FinalObservation(_message.Message):
    __slots__ = ("env_index", "observation", "reset_info")
    ENV_INDEX_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    RESET_INFO_FIELD_NUMBER: _ClassVar[int]
    env_index: int
    observation: _containers.RepeatedCompositeFieldContainer[NamedTensor]
    reset_info: _containers.RepeatedCompositeFieldContainer[NamedTensor]
    def __init__(self, env_index: _Optional[int] = ..., observation: _Optional[_Iterable[_Union[NamedTensor, _Mapping]]] = ..., reset_info: _Optional[_Iterable[_Union[NamedTensor, _Mapping]]] = ...) -> None: ...

class EnvFailure(_message.Message):
    __slots__ = ("env_index", "message")
    ENV_INDEX_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    env_index: int
    message: str
    def __init__(self, env_index: _Optional[int] = ..., message: _Optional[str] = ...) -> None: ...
