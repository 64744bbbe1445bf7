"""The paper's grid worlds: mazes, task rules, the engine stepping N copies, and the Gymnasium environments."""
