//! A ROS 1 node: registers with a real master over XML-RPC, serves the slave API
//! (`requestTopic`, `publisherUpdate`, `getPid`, `shutdown`), publishes and subscribes
//! over TCPROS. Loopback or any reachable host; one thread per connection.

use crate::msgs::RosMessage;
use crate::tcpros;
use crate::xmlrpc::{self, Value};
use std::collections::{HashMap, HashSet};
use std::marker::PhantomData;
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What went wrong talking ROS.
#[derive(Debug, thiserror::Error)]
#[error("ROS node {node}: {message}")]
pub struct RosError {
    /// The node's name.
    pub node: String,
    /// What happened.
    pub message: String,
}

type Handler = Arc<dyn Fn(&[u8], Instant) + Send + Sync>;

#[derive(Default)]
struct State {
    /// Published topic → its TCPROS port.
    published: HashMap<String, u16>,
    /// Subscribed topic → (type, md5, definition, handler).
    subscribed: HashMap<String, (&'static str, &'static str, &'static str, Handler)>,
    /// (topic, publisher API) pairs already connected.
    connected: HashSet<(String, String)>,
}

/// A node registered with the master.
#[derive(Clone)]
pub struct Node {
    name: String,
    master: String,
    api: String,
    host: String,
    state: Arc<Mutex<State>>,
}

/// A publisher of `M` on one topic.
pub struct Publisher<M> {
    topic: String,
    streams: Arc<Mutex<Vec<TcpStream>>>,
    _m: PhantomData<M>,
}

impl Node {
    /// Starts the node's slave API on `host` (e.g. `127.0.0.1`) and checks the master
    /// at `master` (`http://127.0.0.1:11311/`) answers.
    pub fn new(name: &str, master: &str, host: &str) -> Result<Node, RosError> {
        let err = |message: String| RosError {
            node: name.into(),
            message,
        };
        let listener =
            TcpListener::bind((host, 0)).map_err(|e| err(format!("binding {host}: {e}")))?;
        let port = listener
            .local_addr()
            .map_err(|e| err(e.to_string()))?
            .port();
        let node = Node {
            name: name.into(),
            master: master.into(),
            api: format!("http://{host}:{port}/"),
            host: host.into(),
            state: Arc::default(),
        };
        let me = node.clone();
        xmlrpc::serve(listener, move |method, params| me.slave(method, params));
        node.master_call("getPid", &[Value::Str(node.name.clone())])
            .map_err(|e| {
                err(format!(
                    "the master at {master} does not answer: {}",
                    e.message
                ))
            })?;
        Ok(node)
    }

    /// The node's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    fn error(&self, message: String) -> RosError {
        RosError {
            node: self.name.clone(),
            message,
        }
    }

    /// Calls the master; the ROS status code must be 1; returns the value.
    fn master_call(&self, method: &str, params: &[Value]) -> Result<Value, RosError> {
        let reply = xmlrpc::call(&self.master, method, params).map_err(|e| self.error(e))?;
        match reply.as_array() {
            Some([code, msg, value]) if code.as_int() == Some(1) => Ok(value.clone()),
            Some([_, msg, _]) => Err(self.error(format!(
                "{method}: the master says {}",
                msg.as_str().unwrap_or("?")
            ))),
            _ => Err(self.error(format!("{method}: an unexpected answer {reply:?}"))),
        }
    }

    /// The slave API.
    fn slave(&self, method: &str, params: &[Value]) -> Value {
        let ok = |v: Value| Value::Array(vec![Value::Int(1), Value::Str(String::new()), v]);
        match method {
            "requestTopic" => {
                let topic = params.get(1).and_then(Value::as_str).unwrap_or_default();
                let port = self.state.lock().unwrap().published.get(topic).copied();
                match port {
                    Some(p) => ok(Value::Array(vec![
                        Value::Str("TCPROS".into()),
                        Value::Str(self.host.clone()),
                        Value::Int(i64::from(p)),
                    ])),
                    None => Value::Array(vec![
                        Value::Int(-1),
                        Value::Str(format!("{topic} is not published here")),
                        Value::Array(vec![]),
                    ]),
                }
            }
            "publisherUpdate" => {
                let topic = params
                    .get(1)
                    .and_then(Value::as_str)
                    .unwrap_or_default()
                    .to_string();
                let pubs = params
                    .get(2)
                    .and_then(Value::as_array)
                    .unwrap_or_default()
                    .to_vec();
                self.connect_publishers(&topic, &pubs);
                ok(Value::Int(0))
            }
            "getPid" => ok(Value::Int(i64::from(std::process::id()))),
            "shutdown" | "paramUpdate" => ok(Value::Int(0)),
            "getBusInfo" | "getSubscriptions" | "getPublications" => ok(Value::Array(vec![])),
            "getMasterUri" => ok(Value::Str(self.master.clone())),
            other => Value::Array(vec![
                Value::Int(-1),
                Value::Str(format!("{other} is not implemented")),
                Value::Int(0),
            ]),
        }
    }

    /// Advertises `topic` and registers it with the master.
    pub fn advertise<M: RosMessage>(&self, topic: &str) -> Result<Publisher<M>, RosError> {
        let listener = TcpListener::bind((self.host.as_str(), 0))
            .map_err(|e| self.error(format!("binding a TCPROS port: {e}")))?;
        let port = listener
            .local_addr()
            .map_err(|e| self.error(e.to_string()))?
            .port();
        let streams: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let (name, topic_s, sink) = (self.name.clone(), topic.to_string(), streams.clone());
        std::thread::spawn(move || {
            for stream in listener.incoming().flatten() {
                let mut stream = stream;
                let Ok(h) = tcpros::read_header(&mut stream) else {
                    continue;
                };
                let md5 = h.get("md5sum").map(String::as_str).unwrap_or("");
                if md5 != "*" && md5 != M::MD5 {
                    let e = format!("md5sum {md5} does not match {} ({})", M::MD5, M::TYPE);
                    tcpros::write_header(&mut stream, &[("error", &e)]).ok();
                    continue;
                }
                let reply = [
                    ("callerid", name.as_str()),
                    ("topic", topic_s.as_str()),
                    ("type", M::TYPE),
                    ("md5sum", M::MD5),
                    ("message_definition", M::DEFINITION),
                    ("latching", "0"),
                ];
                if tcpros::write_header(&mut stream, &reply).is_ok() {
                    stream.set_nodelay(true).ok();
                    sink.lock().unwrap().push(stream);
                }
            }
        });
        self.state
            .lock()
            .unwrap()
            .published
            .insert(topic.into(), port);
        self.master_call(
            "registerPublisher",
            &[
                Value::Str(self.name.clone()),
                Value::Str(topic.into()),
                Value::Str(M::TYPE.into()),
                Value::Str(self.api.clone()),
            ],
        )?;
        Ok(Publisher {
            topic: topic.into(),
            streams,
            _m: PhantomData,
        })
    }

    /// Subscribes to `topic`: `callback` gets each message and when it was read.
    pub fn subscribe<M, F>(&self, topic: &str, callback: F) -> Result<(), RosError>
    where
        M: RosMessage,
        F: Fn(M, Instant) + Send + Sync + 'static,
    {
        let handler: Handler = Arc::new(move |bytes, at| {
            if let Some(m) = M::decode(bytes) {
                callback(m, at);
            }
        });
        self.state
            .lock()
            .unwrap()
            .subscribed
            .insert(topic.into(), (M::TYPE, M::MD5, M::DEFINITION, handler));
        let pubs = self.master_call(
            "registerSubscriber",
            &[
                Value::Str(self.name.clone()),
                Value::Str(topic.into()),
                Value::Str(M::TYPE.into()),
                Value::Str(self.api.clone()),
            ],
        )?;
        self.connect_publishers(topic, pubs.as_array().unwrap_or_default());
        Ok(())
    }

    /// Connects to every publisher of `topic` not connected yet.
    fn connect_publishers(&self, topic: &str, pubs: &[Value]) {
        for uri in pubs.iter().filter_map(Value::as_str) {
            let key = (topic.to_string(), uri.to_string());
            let sub = {
                let mut st = self.state.lock().unwrap();
                let Some(sub) = st.subscribed.get(topic).cloned() else {
                    return;
                };
                if !st.connected.insert(key.clone()) {
                    continue;
                }
                sub
            };
            let (me, topic, uri) = (self.clone(), topic.to_string(), uri.to_string());
            std::thread::spawn(move || {
                if let Err(e) = me.read_from(&topic, &uri, &sub) {
                    eprintln!("{}: {topic} from {uri}: {e}", me.name);
                }
                me.state.lock().unwrap().connected.remove(&key);
            });
        }
    }

    /// One subscriber connection: negotiate, then hand every message to the handler.
    fn read_from(
        &self,
        topic: &str,
        uri: &str,
        (ty, md5, def, handler): &(&'static str, &'static str, &'static str, Handler),
    ) -> Result<(), String> {
        let reply = xmlrpc::call(
            uri,
            "requestTopic",
            &[
                Value::Str(self.name.clone()),
                Value::Str(topic.into()),
                Value::Array(vec![Value::Array(vec![Value::Str("TCPROS".into())])]),
            ],
        )?;
        let proto = match reply.as_array() {
            Some([c, _, p]) if c.as_int() == Some(1) => p.as_array().unwrap_or_default().to_vec(),
            _ => return Err(format!("requestTopic refused: {reply:?}")),
        };
        let (host, port) = match proto.as_slice() {
            [_, Value::Str(h), Value::Int(p)] => (h.clone(), *p as u16),
            _ => return Err(format!("an unusable protocol answer {proto:?}")),
        };
        let mut stream = TcpStream::connect((host.as_str(), port)).map_err(|e| e.to_string())?;
        stream.set_nodelay(true).ok();
        tcpros::write_header(
            &mut stream,
            &[
                ("callerid", &self.name),
                ("topic", topic),
                ("type", ty),
                ("md5sum", md5),
                ("message_definition", def),
                ("tcp_nodelay", "1"),
            ],
        )
        .map_err(|e| e.to_string())?;
        let h = tcpros::read_header(&mut stream)?;
        if let Some(e) = h.get("error") {
            return Err(format!("the publisher refused: {e}"));
        }
        // The publisher closing the connection (it ended) is the normal end.
        while let Ok(body) = tcpros::read_frame(&mut stream, 1 << 24) {
            handler(&body, Instant::now());
        }
        Ok(())
    }

    /// Unregisters every topic with the master (best effort).
    pub fn shutdown(&self) {
        let (pubs, subs): (Vec<String>, Vec<String>) = {
            let st = self.state.lock().unwrap();
            (
                st.published.keys().cloned().collect(),
                st.subscribed.keys().cloned().collect(),
            )
        };
        for (method, topics) in [
            ("unregisterPublisher", pubs),
            ("unregisterSubscriber", subs),
        ] {
            for t in topics {
                self.master_call(
                    method,
                    &[
                        Value::Str(self.name.clone()),
                        Value::Str(t),
                        Value::Str(self.api.clone()),
                    ],
                )
                .ok();
            }
        }
    }
}

impl<M: RosMessage> Publisher<M> {
    /// Sends `msg` to every connected subscriber (dropping those that went away).
    pub fn publish(&self, msg: &M) {
        let mut body = Vec::with_capacity(128);
        msg.encode(&mut body);
        let mut streams = self.streams.lock().unwrap();
        streams.retain_mut(|s| tcpros::write_frame(s, &body).is_ok());
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.streams.lock().unwrap().len()
    }

    /// The topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}
