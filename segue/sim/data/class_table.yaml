# ADE20K class of every simulated surface, chosen from Gazebo model, link and collision names.
#
# For each collision the importer tries its names from the most specific to the least:
# collision name, link name, then the model names from the innermost (the included model's own
# name, e.g. aws_robomaker_residential_Bed_01) to the outermost (the world's instance name,
# e.g. Bed_01_001). For each name the rules are tried in order and the first whose regex
# `match` is found in it (Python re.search, case-insensitive) gives the class. A name that no
# rule matches passes to the next name; a collision none of whose names match gets `default`.
#
# `class` is an ADE20K (150-class, mmseg order) name from ade20k_classes.txt beside this file.
# `obstacle: false` marks floor-like and ceiling-like surfaces: they are seen by the sensors but
# never block the robot and never appear in 2D slices (collision model, SLAM-map checks).
# The geometry has the last word on that: where a surface named like a floor, ceiling or rug has
# steep faces (|n_z| < 0.5) spanning 0.5 m or more in height (AWS names a storey's walls
# `..._floor_01_walls`), those faces are obstacles with the class of the first obstacle rule its
# names match (else wall), and the import warns (`class_geometry_conflict`).
#
# Coverage: every model of the AWS RoboMaker residential (Small House) and retail (Bookstore)
# sets matches a rule below (test_sim_classes.py checks the shared worlds), plus common names
# of other household and shop models.
default: {class: box, obstacle: true}
rules:
  # structure (non-obstacles first)
  - {match: 'ceiling', class: ceiling, obstacle: false}
  - {match: 'floor(?!lamp|_lamp)|ground_?plane|ground$|^ground', class: floor, obstacle: false}
  - {match: 'carpet|rug|doormat|\bmat\b', class: rug, obstacle: false}
  - {match: 'wall(?!paper)', class: wall}
  - {match: 'window|glass_?pane', class: windowpane}
  - {match: 'handle|door|gate', class: door}
  - {match: 'column|pillar', class: column}
  - {match: 'stair|step', class: stairs}
  - {match: 'railing|banister|bannister', class: railing}
  # pictures and screens before the furniture their names contain (DeskPortrait, TVCabinet)
  - {match: 'portrait|painting|picture|photo|poster', class: painting}
  - {match: 'tv_?cabinet|tv_?stand|media_?console', class: cabinet}
  - {match: '(^|_)tv(_|\d|$)|television', class: television receiver}
  - {match: 'monitor|display', class: monitor}
  - {match: 'computer|laptop|pc_', class: computer}
  - {match: 'tablet|screen|ipad', class: screen}
  - {match: 'logo|sign', class: signboard}
  - {match: '(?<!cup)board', class: bulletin board}
  # furniture
  - {match: 'coffee_?table', class: coffee table}
  - {match: 'night_?stand|bedside|dresser|drawer', class: chest of drawers}
  - {match: 'bookshelf|bookcase', class: bookcase}
  - {match: 'shoe_?rack|shelf|shelves|rack|holder', class: shelf}
  - {match: 'wardrobe|closet', class: wardrobe}
  - {match: 'cabinet|cupboard|locker', class: cabinet}
  - {match: 'cooking_?bench|counter_?top|worktop', class: countertop}
  - {match: 'info_?desk|counter|checkout|cashier', class: counter}
  - {match: 'desk', class: desk}
  - {match: 'kitchen_?island', class: kitchen island}
  - {match: 'table', class: table}
  - {match: 'armchair', class: armchair}
  - {match: 'swivel', class: swivel chair}
  - {match: 'chair', class: chair}
  - {match: 'sofa|couch', class: sofa}
  - {match: 'ottoman|pouf', class: ottoman}
  - {match: 'stool', class: stool}
  - {match: 'bench', class: bench}
  - {match: 'seat', class: seat}
  - {match: 'quilt|blanket|duvet', class: blanket}
  - {match: 'pillow', class: pillow}
  - {match: 'cushion', class: cushion}
  - {match: 'bed', class: bed}
  - {match: 'curtain|drape', class: curtain}
  - {match: 'blind', class: blind}
  - {match: 'mirror', class: mirror}
  # appliances and fixtures
  - {match: 'refrigerator|fridge', class: refrigerator}
  - {match: 'range_?hood|cooker_?hood|hood', class: hood}
  - {match: 'oven', class: oven}
  - {match: 'stove|cooktop', class: stove}
  - {match: 'microwave', class: microwave}
  - {match: 'dishwasher', class: dishwasher}
  - {match: 'washer|washing', class: washer}
  - {match: 'sink|basin', class: sink}
  - {match: 'toilet', class: toilet}
  - {match: 'bath_?tub|bathtub', class: bathtub}
  - {match: 'shower', class: shower}
  - {match: 'fireplace', class: fireplace}
  - {match: 'radiator|heater', class: radiator}
  - {match: 'air_?conditioner|aircon|fan', class: fan}
  - {match: 'chandelier', class: chandelier}
  - {match: 'sconce', class: sconce}
  - {match: 'lamp', class: lamp}
  - {match: 'spot_?light|light', class: light}
  - {match: 'horologe|clock', class: clock}
  # objects
  - {match: 'book', class: book}
  - {match: 'vase', class: vase}
  - {match: 'plant|flower_?pot|tree|cactus', class: plant}
  - {match: 'flower', class: flower}
  - {match: 'trash|bin|garbage|waste|ashcan', class: ashcan}
  - {match: 'ball', class: ball}
  - {match: 'bicycle|bike', class: bicycle}
  - {match: 'magic_?cube|toy|dumbbell|plaything', class: plaything}
  - {match: 'fitness|treadmill|exercise', class: bench}
  - {match: 'tableware|utensil|plate|dish', class: plate}
  - {match: 'bottle', class: bottle}
  - {match: 'basket', class: basket}
  - {match: 'towel', class: towel}
  - {match: 'tray', class: tray}
  - {match: 'speaker|security_?camera|camera|seasoning|box|case', class: box}
  - {match: 'person|human|actor', class: person}
