# Parameters of the semantic mapper (scripts/semantic_mapper,
# segue.ros.semantic_mapper_node.SemanticMapperNodeConfig; docs/ros_api.md, section
# semantic_mapper). Defaults live in that dataclass and the configs it nests (~projection:
# segue.mapping.projection.ProjectionConfig, ~map: segue.mapping.SemanticMapConfig, ~simulated:
# SimulatedExtractorConfig, ~dinov2: Dinov2Config); set here only what the SeGuE setup changes.
# The extractor, the projection source, DINOv2's files and the output folders come from launch
# arguments. An unknown name is an error that lists the valid ones.
{}
