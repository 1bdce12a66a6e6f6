import sys
from pathlib import Path

# test helper modules (tests_paths, scenes, ...) import by name
sys.path.insert(0, str(Path(__file__).resolve().parent))
