// Which view the location's hash names: #/lobby, #/play/ID, #/watch/ID,
// #/research, #/login/TOKEN (a participant link).

export function route() {
  const [, name, id] = location.hash.split("/");
  if (name === "play" && id) return { name: "play", id, watch: false };
  if (name === "watch" && id) return { name: "play", id, watch: true };
  if (name === "research") return { name: "research" };
  if (name === "login" && id) return { name: "login", token: id };
  return { name: "lobby" };
}
